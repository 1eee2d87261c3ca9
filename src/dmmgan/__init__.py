"""dmmgan: diverse 3D human motion prediction (pose and hip trajectory)."""

__version__ = "0.1.0"
