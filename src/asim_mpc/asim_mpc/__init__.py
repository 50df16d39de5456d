"""asim_mpc."""
