"""Networks: the equivariant encoder E, the BC policy and the conditional MDN density."""
