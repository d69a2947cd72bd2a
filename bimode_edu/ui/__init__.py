"""3-D views (meshcat) and the notebooks' widgets."""
