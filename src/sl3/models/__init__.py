"""sl3.models: backbones, controller pi_C, executor pi_E, proposal q (paper section 3-4, Appendix C)."""
