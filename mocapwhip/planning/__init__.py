"""mocapwhip.planning"""
