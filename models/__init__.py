"""Model files of drake_cito, installed as the package ``drake_cito.models``."""
