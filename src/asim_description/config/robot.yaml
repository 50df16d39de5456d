# The robot's physical limits, shared by every node (the sim applies them, the controllers
# plan and clip with the same numbers): one place for both frameworks.
/**:
  ros__parameters:
    friction: 0.2               # sole/ground Coulomb friction coefficient
    torque_limit: 50.0          # N*m, symmetric limit of every actuated joint
