"""The vehicle side: co-simulation master (fmpy), simulated autopilot, MAVLink vehicle endpoint.

Importing this package does not import fmpy; only ``bridge.cosim`` does.
"""
