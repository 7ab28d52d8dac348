"""Main controller: teach/program/playback of job programs, third-order trajectory generation, inverse
kinematics, encoder-pulse setpoints every 16 ms.
"""
