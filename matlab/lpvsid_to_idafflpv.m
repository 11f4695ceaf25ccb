function sys = lpvsid_to_idafflpv(model)
%LPVSID_TO_IDAFFLPV The PBSID toolbox's idafflpv object of an lpvsid model.
%
%   SYS = LPVSID_TO_IDAFFLPV(MODEL) needs the PBSID toolbox on the path. The
%   toolbox keeps m blocks of every matrix, so a matrix that lpvsid stores
%   once (constant: B is n x r) becomes [B 0 ... 0], which is the same map
%   because mu's first entry is 1. The initial state is zero; the sample
%   time is MODEL.Ts, or -1 (unspecified) when unknown. The operating point
%   u0, y0 has no place in idafflpv: a warning says so when it is not zero.
%
%   See also LPVSID_IDENTIFY.
if exist('idafflpv') == 0 %#ok<EXIST>
  error('lpvsid:toolbox', 'lpvsid: lpvsid_to_idafflpv needs the PBSID toolbox''s idafflpv on the path (addpath the toolbox)');
end
n = size(model.A, 1);
m = size(model.A, 2) / n;
l = size(model.C, 1);
if isfield(model, 'r')
  r = model.r;
else
  % As the binary reads a file without r: m blocks where the sizes allow.
  r = size(model.B, 2) / m;
  if r ~= round(r) || ~any(size(model.D, 2) == [r, r * m])
    r = size(model.B, 2);
  end
end
A = blocks(model.A, n, m);
B = blocks(model.B, r, m);
C = blocks(model.C, n, m);
D = blocks(model.D, r, m);
K = blocks(model.K, l, m);
Ts = -1;
if isfield(model, 'Ts') && model.Ts > 0
  Ts = model.Ts;
end
if (isfield(model, 'u0') && any(model.u0(:))) || (isfield(model, 'y0') && any(model.y0(:)))
  warning('lpvsid:offsets', 'lpvsid: the model works around an operating point u0, y0, which idafflpv does not hold: subtract u0 from the inputs and y0 from the outputs yourself');
end
sys = idafflpv(A, B, C, D, K, zeros(n, 1), Ts);
end

function X = blocks(X, width, m)
% X as m blocks of WIDTH columns: a constant matrix (one block) as [X 0 ... 0].
if size(X, 2) == width && m > 1
  X = [X, zeros(size(X, 1), width * (m - 1))];
elseif size(X, 2) ~= width * m
  error('lpvsid:model', 'lpvsid: a %dx%d matrix is neither one block nor m = %d blocks of %d columns', size(X, 1), size(X, 2), m, width);
end
end
