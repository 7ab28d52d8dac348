"""Axis controller: ten-point linear interpolation (1.6 ms), PI position loop on encoder pulses, D/A
speed command.
"""
