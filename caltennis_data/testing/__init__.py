"""Test helpers shipped with the package: small generated inputs with known ground truth."""
