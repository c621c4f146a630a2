"""mocapwhip.whip"""
