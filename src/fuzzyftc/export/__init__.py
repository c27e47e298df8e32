"""The controller as embeddable C: generated from the law's own definition, checked in closed loop."""
