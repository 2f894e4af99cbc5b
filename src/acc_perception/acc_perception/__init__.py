"""acc_perception package."""
