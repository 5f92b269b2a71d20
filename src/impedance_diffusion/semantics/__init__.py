"""The semantic layer, above perception and retrieval: perceived obstacles associated to impedance parameters."""
