"""RLS friction estimator for adaptive friction compensation of the Furuta pendulum."""
