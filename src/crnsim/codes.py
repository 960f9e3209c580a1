"""Codes shared by the layers, in a leaf module that imports nothing of crnsim.

The FC's visibility table (:attr:`crnsim.policies.View.visibility`) holds one of three
codes per (node, track); the fusion center writes them and the policies read them.
"""

#: j ∈ 𝒩_k,FC: node k reported track j when last polled.
VISIBLE = 1
#: Node k has not been polled since track j began.
UNKNOWN = 0
#: j ∈ Ñ_k,FC: node k was polled and did not report track j.
NOT_VISIBLE = -1
