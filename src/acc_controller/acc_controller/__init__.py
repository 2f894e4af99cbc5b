"""acc_controller package."""
