"""The bring-up of the biped system: what the nodes share (the topics and their
conversions, how a node runs, markers, timing), the log (``log``) and the operator's tools
(``tools``)."""
