# Ground truth of the simulated robot, published by the sim once per control step.
# Planar robot: everything lives in the world x-z plane, rotations are about world +y.
# "Moving bodies" are link2..link5 (everything above the ankle); the foot and the knob
# (link1) are welded together and carry no momentum while the foot is flat.

std_msgs/Header header            # stamp: simulation time of this state; frame_id: "world"

# Actuated joints joint1..joint4, the same values as /joint_states of this stamp (so that a
# node needing both subscribes to one topic)
float64[4] joint_position         # rad
float64[4] joint_velocity         # rad/s

# Foot frame origin O (sole centre, under the ankle) and its motion, world frame
float64 foot_x                    # m
float64 foot_z                    # m
float64 foot_pitch                # rad, rotation of the foot about world +y
float64 foot_vx                   # m/s
float64 foot_vz                   # m/s
float64 foot_pitch_rate           # rad/s

# Centre of mass, world frame
float64 com_x                     # m, CoM of the moving bodies
float64 com_z                     # m, CoM of the moving bodies
float64 com_total_x               # m, CoM of the whole robot (foot and knob included)
float64 com_total_z               # m, CoM of the whole robot

# Centroidal momentum of the moving bodies, about their CoM, world axes
float64 k                         # N*m*s, angular momentum about +y
float64 l_x                       # N*s, linear momentum along x
float64 l_z                       # N*s, linear momentum along z
float64 l_total_x                 # N*s, linear momentum of the whole robot along x
float64 l_total_z                 # N*s, linear momentum of the whole robot along z

# Total contact wrench that the ground applies to the foot, expressed at the foot
# origin O = (foot_x, foot_z), world axes
float64 contact_fx                # N
float64 contact_fz                # N
float64 contact_n                 # N*m, moment about +y at O
float64 cop_x                     # m, world x of the centre of pressure (NaN without contact)
float64 cop_margin                # m, distance from the CoP to the nearer sole edge (negative: outside)
bool in_contact                   # true when the sole touches the ground

# Balance
bool push_active                  # a push force acts over the step that starts at this state
bool fallen                       # balance lost (latched until /asim/reset)
string fallen_reason              # why, empty while standing
uint32 episode                    # incremented by each /asim/reset; controllers re-initialise on a change
