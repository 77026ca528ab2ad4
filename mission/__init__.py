"""The offboard side: guidance math (numpy in, numpy out) and the MAVLink client link.

Never imports the bridge's simulation internals: vehicles are known only through MAVLink.
"""
