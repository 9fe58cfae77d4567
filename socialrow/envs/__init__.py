"""PettingZoo environments on highway-env."""
