"""biped_sim_node."""
