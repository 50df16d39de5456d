"""asim_wbc."""
