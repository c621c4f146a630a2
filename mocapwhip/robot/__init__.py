"""mocapwhip.robot"""
