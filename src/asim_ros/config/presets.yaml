# Named sets of parameter overrides. `--preset NAME` (scripts/run.sh, push_sweep.py, bench.py)
# stands for one `--set` per line of `set`, in this order and at the place of the option among the
# --set options: a --set after it overrides the preset's value. Each preset is one of the
# proposed framework's anchor variants, each on top of the one before, measured in
# results/push_recovery.md (the push sweeps of the last three are in results/NAME/).
contact_consistent:
  about: the contact-consistent anchor layer (decay realisation)
  set:
    - wbc.anchor=contact_consistent
contact_consistent_soft_hip:
  about: ... with the softer hip strategy in the design (moment weight 0.1, k weight 4)
  set:
    - wbc.anchor=contact_consistent
    - all.design_moment_weight=0.1
    - all.design_state_weights=[25.0,25.0,4.0,1.0,1.0]
contact_consistent_release:
  about: ... and released while the capture point is beyond the sole (those steps uncertified)
  set:
    - wbc.anchor=contact_consistent
    - all.design_moment_weight=0.1
    - all.design_state_weights=[25.0,25.0,4.0,1.0,1.0]
    - wbc.anchor_release=capture_point
contact_consistent_release_lz_price:
  about: ... and a cheaper l_z_dot in the anchor's compromise
  set:
    - wbc.anchor=contact_consistent
    - all.design_moment_weight=0.1
    - all.design_state_weights=[25.0,25.0,4.0,1.0,1.0]
    - wbc.anchor_release=capture_point
    - wbc.anchor_compromise_weights=[1.0,1.0,0.01]
