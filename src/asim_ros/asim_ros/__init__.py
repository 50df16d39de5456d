"""asim_ros: the rclpy glue every asim node uses: typed parameters from YAML, QoS, stamps and topic
names, diagnostics, node main, the nodes' console scripts, process roles, the composed-process container and the one table
of the graph.
"""
