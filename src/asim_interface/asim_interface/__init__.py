"""asim_interface."""
