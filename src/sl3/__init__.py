"""sl3: (SL)^3, skill induction and planning with latent language (Sharma, Torralba, Andreas, ACL 2022)."""

__version__ = "0.1.0"
