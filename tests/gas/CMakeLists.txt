# Gas solver (issue 3). Placeholder until the solver lands.
