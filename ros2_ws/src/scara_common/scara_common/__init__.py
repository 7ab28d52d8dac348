"""Robot description shared by controllers and plant: parameter file, SI conversion, timebase,
kinematics, URDF, topic contract.
"""
