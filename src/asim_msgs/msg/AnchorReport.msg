# What the proposed framework's contact-consistent anchor layer did for one state
# (wbc.anchor: contact_consistent; asim_wbc/contact_consistent.py), published by the wbc with
# each torque it computes. The interface restarts its certified bound when `certified` is
# false: the torque then neither realised the interface's u_task nor kept the simulation
# function's decay, so the step from this state is outside the theory.
std_msgs/Header header            # stamp: the /joint_states stamp the torque answers; frame_id: "foot"
string stage                      # which stage answered: exact, template, decay, relaxed, fallback or
                                  # released (the capture point beyond the sole, wbc.anchor_release)
bool exact                        # the interface's u_task was realised (on the fixed-foot model)
bool certified                    # the step keeps the certificate: exact and not released, or the
                                  # decay stage's answer (V decays at the design's rate without u_task exact)
bool template_changed             # the template input used differs from the plan's
bool saturated                    # a joint torque is at its limit
float64[3] u_task                 # [k_dot N*m, l_x_dot N, l_z_dot N] the model realises under the torque
float64[3] u_task_interface       # the interface's u_task for the template input used (the
                                  # /asim/momentum_rate command while the template is not moved)
float64 u_lip_plan                # m, template CoP of the plan (from /asim/momentum_rate)
float64 u_lip_used                # m, template CoP the answer used
float64 cwc_margin                # smallest exact contact-wrench-cone margin of u_task on the whole
                                  # sole at the measured CoM (>= 0: inside; N or N*m, as its rows)
uint32 iterations                 # QP iterations of the template, decay and relaxed stages (0: exact)
