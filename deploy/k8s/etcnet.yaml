# etcnet run k8s on Kubernetes: paper, N = 6 agents, image etcnet:latest
# (etcnet deploy k8s scenarios/paper.toml --run-id k8s --image etcnet:latest; docs/deployment.md)
---
apiVersion: "v1"
kind: "ConfigMap"
metadata:
  name: "etcnet-scenario"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "scenario"
    etcnet/run: "k8s"
data:
  scenario.toml: |2
    # The example of Section 5 of Liu, Sun, Dou, Chen: six agents, a harmonic oscillator each.
    name = "paper"
    description = "Section 5 example of the paper: A = [[0, 1], [-1, 0]], B = [1, 1]', K = [-2.2, -1.1]"

    [system]
    A = [[0.0, 1.0], [-1.0, 0.0]]
    B = [[1.0], [1.0]]
    K = [[-2.2, -1.1]]

    [graph]
    laplacian = [
      [ 3,  0,  0, -1, -1, -1],
      [-1,  1,  0,  0,  0,  0],
      [-1, -1,  2,  0,  0,  0],
      [-1,  0,  0,  1,  0,  0],
      [ 0,  0,  0, -1,  1,  0],
      [ 0,  0,  0,  0, -1,  1],
    ]

    [agents]
    x0 = [[0.4, 0.3], [0.5, 0.2], [0.6, 0.1], [0.7, 0.0], [0.8, -0.1], [0.4, -0.2]]

    [trigger]
    rule = "predictor"
    c0 = 0.0
    c1 = 0.6
    alpha = 0.4

    [predictor]
    init = "relay"

    [run]
    h = 0.01
    T = 20.0
    delay = 1
    seed = 0
    sigma = 0.0
---
apiVersion: "v1"
kind: "PersistentVolumeClaim"
metadata:
  name: "etcnet-runs"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "supervisor"
    etcnet/run: "k8s"
spec:
  accessModes:
    - "ReadWriteOnce"
  resources:
    requests:
      storage: "1Gi"
---
apiVersion: "v1"
kind: "Service"
metadata:
  name: "etcnet-router"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "router"
    etcnet/run: "k8s"
spec:
  clusterIP: "None"
  selector:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "router"
    etcnet/run: "k8s"
  ports:
    - name: "zenoh"
      port: 7447
      targetPort: 7447
      protocol: "TCP"
---
apiVersion: "apps/v1"
kind: "Deployment"
metadata:
  name: "etcnet-router"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "router"
    etcnet/run: "k8s"
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: "etcnet"
      app.kubernetes.io/component: "router"
      etcnet/run: "k8s"
  template:
    metadata:
      labels:
        app.kubernetes.io/name: "etcnet"
        app.kubernetes.io/component: "router"
        etcnet/run: "k8s"
    spec:
      restartPolicy: "Always"
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: "router"
          image: "etcnet:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "etcnet"
            - "router"
            - "-l"
            - "tcp/0.0.0.0:7447"
          ports:
            - name: "zenoh"
              containerPort: 7447
          readinessProbe:
            tcpSocket:
              port: 7447
            periodSeconds: 1
---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "etcnet-supervisor"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "supervisor"
    etcnet/run: "k8s"
spec:
  backoffLimit: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: "etcnet"
        app.kubernetes.io/component: "supervisor"
        etcnet/run: "k8s"
    spec:
      restartPolicy: "Never"
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: "supervisor"
          image: "etcnet:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "etcnet"
            - "run"
            - "/scenario/scenario.toml"
            - "--external"
            - "--run-id"
            - "k8s"
            - "--rule"
            - "predictor"
            - "--init"
            - "relay"
            - "--scale"
            - "1"
            - "-e"
            - "tcp/etcnet-router:7447"
            - "--router-timeout"
            - "120"
            - "--out"
            - "/runs/k8s"
          volumeMounts:
            - name: "scenario"
              mountPath: "/scenario"
              readOnly: true
            - name: "runs"
              mountPath: "/runs"
      volumes:
        - name: "scenario"
          configMap:
            name: "etcnet-scenario"
        - name: "runs"
          persistentVolumeClaim:
            claimName: "etcnet-runs"
---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "etcnet-agents"
  labels:
    app.kubernetes.io/name: "etcnet"
    app.kubernetes.io/component: "agent"
    etcnet/run: "k8s"
spec:
  completionMode: "Indexed"
  completions: 6
  parallelism: 6
  backoffLimit: 18
  template:
    metadata:
      labels:
        app.kubernetes.io/name: "etcnet"
        app.kubernetes.io/component: "agent"
        etcnet/run: "k8s"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: "agent"
          image: "etcnet:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "etcnet"
            - "agent"
            - "/scenario/scenario.toml"
            - "--id"
            - "auto"
            - "--run"
            - "k8s"
            - "--rule"
            - "predictor"
            - "--init"
            - "relay"
            - "-e"
            - "tcp/etcnet-router:7447"
            - "--checkpoint"
            - "/checkpoints"
            - "--resume"
          volumeMounts:
            - name: "scenario"
              mountPath: "/scenario"
              readOnly: true
            - name: "checkpoints"
              mountPath: "/checkpoints"
      volumes:
        - name: "scenario"
          configMap:
            name: "etcnet-scenario"
        - name: "checkpoints"
          emptyDir: {}
