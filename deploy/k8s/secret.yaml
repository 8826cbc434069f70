# Bearer tokens: one line per token, "ROLE sha256:HEX label", the SHA-256
# of the token, never the token itself. The line below is a placeholder no
# token matches: the server starts, and refuses every call but health and
# reflection. Make the real lines and put them here (or create the Secret
# from the file instead of applying this one):
#
#   motioncost token add --role admin --tokens tokens --label ops   # prints the token once
#   kubectl create secret generic motioncost-tokens --from-file=tokens=tokens \
#     --dry-run=client -o yaml | kubectl apply -f -
#
# The server re-reads the file on SIGHUP, once the kubelet has synced the
# change into the pod: `kubectl exec deploy/motioncost -- sh -c 'kill -HUP 1'`.
apiVersion: v1
kind: Secret
metadata:
  name: motioncost-tokens
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
type: Opaque
stringData:
  tokens: |
    admin sha256:0000000000000000000000000000000000000000000000000000000000000000 placeholder
