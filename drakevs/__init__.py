"""drakevs: visual servo control on Drake (IBVS, PBVS, 2.5D, Kermorgant-Chaumette 2011 and the weighted hybrid)."""
__version__ = "0.1.0"
