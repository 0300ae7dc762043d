"""Grasp trials at scale: many executions of planned configurations under injected pose error,
through the daemon's executor and the real BH8-280 driver on the fake, in simulated time.

``run`` executes one trial on a virtual-time event loop; ``pool`` spreads trials over worker
processes, records them in the execution log and summarises them.
"""
