"""Data: case folders, the atlas coordinate map, the contract's crop geometry, camera and pose
helpers, and where the shared real data lives."""
