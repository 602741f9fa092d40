"""Sea-RAFT optical flow (princeton-vl/SEA-RAFT), variants S, M and L."""
