"""Domains: grid maps, the ground grid env, abstract room MDPs, automaton tasks, the continuous robot."""
