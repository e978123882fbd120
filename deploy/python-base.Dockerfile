# A stand-in for python:3.11-slim built from Debian's own packages, for machines that reach Debian's mirror but
# not Docker Hub: tests/e2e/test_compose_engine.py imports a debootstrap'ed bookworm (python3 is 3.11 there,
# with python3-venv) as pamcts-debian:bookworm and builds this as python:3.11-slim, so the Dockerfile is unchanged.
FROM pamcts-debian:bookworm
# The building machine's trust store (a proxy's CA included), which pip is told to use (else it keeps certifi's).
COPY ca-certificates.crt /etc/ssl/certs/ca-certificates.crt
RUN python3 -m venv /usr/local/python
ENV PATH=/usr/local/python/bin:$PATH LANG=C.UTF-8 PIP_CERT=/etc/ssl/certs/ca-certificates.crt
CMD ["python3"]
