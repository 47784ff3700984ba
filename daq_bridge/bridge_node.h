/* bridge_node: daq_bridge's node logic (the program, bridge_main.c, is options and
 * configuration): the CAN socket and the LCM node around the bridge (bridge.c),
 * PEA_COMMAND and the arm/disarm PEA_PARAM (with their MAC check when keyed),
 * PEA_BRIDGE_STATUS, and the run loop: one ppoll on both sockets, CAN frames drained
 * in batches first, then LCM, then the setpoint tick and the status when due. */
#ifndef PEA_BRIDGE_NODE_H
#define PEA_BRIDGE_NODE_H

#include <signal.h>
#include <stdbool.h>

#include "node_config.h"
#include "pea_auth.h"
#include "pea_node.h"

/* Runs until *stop_requested. auth: the command key (NULL: unsigned accepted; then
 * arming an interface backed by a device is refused unless insecure); the node takes
 * it over and destroys it. rx_buffer_bytes: the CAN receive buffer to ask for.
 * Returns the exit status: 0 stopped, 3 CAN or LCM failure, 4 two senders of
 * PEA_COMMAND were heard (pea_guard.h: safe, arming refused), said on stderr. */
int bridge_node_run(const node_config_t *cfg, const pea_node_config_t *node_cfg, pea_auth_t *auth, bool insecure,
                    int rx_buffer_bytes, volatile sig_atomic_t *stop_requested);

#endif
