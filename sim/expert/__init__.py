"""GA-RF, the expert: chromosome, construction, offspring, local search, repulsion penalty."""
