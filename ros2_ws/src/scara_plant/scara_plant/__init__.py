"""Plant emulator: integrated manipulator + DC motor model (12 states), RK4 over the PWM fine time
intervals, encoder and current sensing.
"""
