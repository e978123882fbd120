"""The nodes of the daemon and their runtime: Zenoh sessions, the agent node, the node CLI, the demo."""
