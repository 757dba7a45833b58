"""What every quad-vision package needs once (see README.md)."""
