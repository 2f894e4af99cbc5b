"""acc_sim package."""
