"""Servo driver: speed A/D, pulse-count speed, PI speed (1.0 ms) and current (0.2 ms) loops, PWM
generator with dead and storage time.
"""
