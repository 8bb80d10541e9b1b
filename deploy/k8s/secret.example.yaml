# EXAMPLE ONLY - NOT LISTED IN kustomization.yaml, DO NOT APPLY AS IT IS.
#
# The bearer token of the admin API (GEARBOX_ADMIN_TOKEN in deployment.yaml). The value below is
# a placeholder: anyone who reads this repository knows it. Create the real Secret with a random
# token instead:
#
#   kubectl create secret generic gearbox-diag-admin \
#     --from-literal=token="$(head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \n')"
#
# or copy this file outside the repository, replace the value and apply the copy.
apiVersion: v1
kind: Secret
metadata:
  name: gearbox-diag-admin
  labels:
    app.kubernetes.io/name: gearbox-diag
type: Opaque
stringData:
  token: PLACEHOLDER-replace-with-a-random-token
