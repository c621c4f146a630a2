"""mocapwhip.reports"""
