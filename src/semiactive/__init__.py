"""semiactive: virtual semi-active damping force control with online impedance learning."""

__version__ = "0.1.0"
