"""An example msdpn model plugin."""
