"""Routes for a team of drones over survey waypoints (SPEC section 10).

``nearest``: the nearest-neighbour round robin baseline; ``bounds``: lower bounds on the
longest route; ``solver`` / ``pyvrp_backend``: optimising planners; ``plan``: result types.
"""
