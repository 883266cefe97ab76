"""Ground station: the leader-follower potential-field formation (paper sections II-IV)."""
