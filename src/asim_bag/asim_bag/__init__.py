"""asim_bag: recording and reading MCAP bags of the asim graph: the bag reader and writer, the
recorder node, replay, and one bag-to-arrays reader for plots, videos and soak reports.
"""
