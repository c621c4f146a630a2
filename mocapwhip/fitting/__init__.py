"""mocapwhip.fitting"""
