"""The fitness of eq. (11)-(13): its arithmetic (equations) and the terms built from the config's
[fitness] section (terms) that the episode loop calls."""
from animata.fitness.equations import (arrival, crowded, crowding_factor, destinations, fitness, light_term,
                                       pattern_fitness, products, propulsive_velocity, toward)
from animata.fitness.terms import Episode, Step, Tally, accumulate, build, finish, reset, window_steps

__all__ = ["arrival", "crowded", "crowding_factor", "destinations", "fitness", "light_term", "pattern_fitness",
           "products", "propulsive_velocity", "toward", "Episode", "Step", "Tally", "accumulate", "build",
           "finish", "reset", "window_steps"]
